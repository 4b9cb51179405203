"""Synthetic facial-hair captures with ground truth. Never imports ``strandcap.stages``."""
