"""What a run computes, as values: the RAIL protocol (:mod:`.rail`), the letter on the board
(:mod:`.letters`), the LASA protocols (:mod:`.lasa`), sweep files (:mod:`.sweep`) and the full
benchmark (:mod:`.benchmark`). A job's command line parses into one of these; nothing here
parses a command line."""
