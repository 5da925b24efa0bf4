"""How a run is carried out without losing anything: the run layer (:mod:`.run`), results
tables keyed by identity (:mod:`.results`), the executors (:mod:`.executor`, the process pool;
:mod:`.ray_executor`, a Ray cluster), episodes and their rows (:mod:`.episodes`,
:mod:`.episode_row`), the code version (:mod:`.code_version`), provenance, output folders and
atomic files."""
