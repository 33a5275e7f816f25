"""Planar dynamics of a self-balancing dicycle and its rider (Shaw & Hsieh, EVS26 2012)."""
