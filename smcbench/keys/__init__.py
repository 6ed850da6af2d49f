"""Published maintainer public keys (``maintainers.json``): the keys whose signatures mark a
record ✓ verified.  Only public keys are here; private keys never enter the repository."""
