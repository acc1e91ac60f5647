"""Figures in the style of the paper (Fig. 8, 10, 11), made from recorded runs."""
