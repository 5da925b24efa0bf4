"""The READMEs and figures of the runs: RAIL (:mod:`.rail`), the letter on the board
(:mod:`.letters`), LASA (:mod:`.lasa`); rebuilt from the results files alone."""
