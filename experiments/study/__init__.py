"""Meyer et al. 2016's Fig. 3 study on the public ``hector`` API, one module per command group
(experiments/reproduction.py assembles their commands): :mod:`.plumbing` (candidates, running
and reading a study, statistics), :mod:`.single_cylinder` (Fig. 3A-D), :mod:`.clutter`
(Fig. 3E/F, random worlds, tables), :mod:`.run_folders` (collision anatomy, trajectories),
:mod:`.posture`, :mod:`.panels` (Fig. 3's data and counts) and :mod:`.figure3` (its drawing)."""
