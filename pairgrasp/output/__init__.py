"""What pairgrasp hands out (leaves: nothing in the core imports them): the plan/1 JSON document
and printed tables (report.py), exports for other tools (export.py), matplotlib figures
(figures.py) and the interactive 3D page (page.py)."""
