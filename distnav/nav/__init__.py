"""Navigation: the embedding database, the region selector, the navigator and evaluation."""
