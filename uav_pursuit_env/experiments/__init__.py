"""The experiment harness: the dissertation's cases (:mod:`.reproduce`), where Monte Carlo tasks
run (:mod:`.backends`: this process, local workers, or a Ray cluster), episode runners
(:mod:`.episodes`) and the estimation bound of a case (:mod:`.bounds`)."""
