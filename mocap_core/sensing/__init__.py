"""Sensing: accelerometer device models, sensor layouts, the simulations of readings from motion
capture (what they share in :mod:`.physics`; :mod:`.ideal`, :mod:`.randomized` and :mod:`.other`;
by name in :mod:`.catalogue`), and the one bone-name resolver (:mod:`.bones`)."""
