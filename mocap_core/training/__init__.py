"""Training: a method fitted on a motion database into a model package (:mod:`.fit`), and the
training job (:mod:`.job`: what to train, run by :func:`~.job.train`) run in a child process
(:mod:`.process`, the parent's side; :mod:`.child`, the child's) so the program that asked for it
(Blender) keeps its main thread and the training can be cancelled."""
