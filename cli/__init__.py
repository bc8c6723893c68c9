"""The `distnav` command line (installed as the package ``distnav_cli``)."""
