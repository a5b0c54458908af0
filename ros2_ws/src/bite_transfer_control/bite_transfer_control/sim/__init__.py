"""The fake hardware's simulation (node-free): the PyBullet world, its camera and its person."""
