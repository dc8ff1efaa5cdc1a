"""``make bench``: igps's speed figures, measured on this machine; not part of the installed package."""
