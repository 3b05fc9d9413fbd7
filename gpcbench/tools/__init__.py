"""Developer and CI tools (``python -m gpcbench.tools.<name>``)."""
