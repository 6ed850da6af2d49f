"""One run of the evaluator: the method's confined process, the declared message format
between it and the evaluator, and (in later modules) scoring and the record."""
