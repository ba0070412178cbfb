"""The methods: one module per method family around one contract (:mod:`.estimator`, with its
parameter and array declarations in :mod:`.params` and :mod:`.arrays`, its training data in
:mod:`.data` and the numeric helpers in :mod:`.numeric`) and one declarative registry
(:mod:`.registry`)."""
