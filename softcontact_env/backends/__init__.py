"""The two simulation backends behind :class:`softcontact_env.envs.SoftContactEnv`.

``reduced``: the batched 1-DOF model along the surface normal (numpy, with compiled
kernels in ``kernels``); ``pybullet``: the KUKA LBR iiwa arm in PyBullet (the only module
that imports ``pybullet``).
"""
