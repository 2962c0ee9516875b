"""SN-CBF: the sequential neural barrier B(x, h), its losses, data and two-phase training."""
