"""Derive the skeleton of ``shoulder`` from the DAS4 OpenSim model.

Reads ``das4_v4.osim`` and ``Geometry/*.vtp`` of the Dynamic Arm Simulator
(github.com/AbdnBiomechEng/arm-model, commit 2ca450f, MIT licence) and writes

* ``urdf/shoulder.urdf``  six links (thorax, clavicle, scapula, humerus, ulna,
  radius) and five joints (sc, ac, gh floating; hu, ru revolute);
* ``urdf/shoulder.json``  what a URDF cannot hold: markers, the thorax
  ellipsoid and the scapular contact points, the conoid points, the joint
  angle conventions and ranges, the lumped hand and a reference subject;
* ``urdf/muscles_delft.json``  the 138 shoulder and elbow muscle elements of
  DAS4 (28 muscles), their parameters, path points and wrap objects;
* ``urdf/muscles_quental.json``  the same merged into the 21 muscles and 69
  bundles of Quental et al. (2016) (see docs/muscles.md for the rule);
* ``meshes/*.stl``        binary STL bone surfaces in the link frames.

Every link frame has the origin of the DAS4 body frame, with its axes
re-expressed in ISB orientation (x anterior, y up, z lateral):
``v = M @ v_file`` with ``M = [[0, 0, -1], [0, 1, 0], [1, 0, 0]]``.
No scaling happens here; the loader scales to a subject.

The output is byte-for-byte deterministic: numbers are rounded to ten
significant digits, JSON keys are sorted, lines end with ``\\n``.

The modules, each importing only those above it (and never the ``shoulder`` package):

* :mod:`das4.osim`      reading the OpenSim file (:class:`~das4.osim.Osim`, ``DataFileError``);
* :mod:`das4.writers`   deterministic numbers, JSON and binary STL, writing the files;
* :mod:`das4.skeleton`  links, joints, inertia, the lumped hand, markers, the
  reference subject, ``shoulder.json`` and the URDF;
* :mod:`das4.meshes`    the .vtp surfaces to STL;
* :mod:`das4.muscles`   the Delft and Quental muscle sets and their rules;
* :mod:`das4.build`     every output file in memory, step by step;
* :mod:`das4.cli`       the command line, run by ``python tools/import_das4.py``.

See docs/data.md and docs/muscles.md for every mapping.
"""
