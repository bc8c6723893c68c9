"""`python -m distnav_cli ...`: the same app as the `distnav` command (the form `torchrun -m` launches)."""

from .main import main

if __name__ == "__main__":
    main(prog_name="distnav")
