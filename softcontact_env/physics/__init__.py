"""The physics of the task, shared by both backends (batched numpy, SI units).

``tissue``: the Young's-modulus field and the contact laws; ``motion``: the surface's
motion; ``probe``: the 20 Hz excitation; ``sensor``: the wrist force/torque sensor;
``filters``: the FIR filters; ``contact``: all of them stepped together
(:class:`~softcontact_env.physics.contact.ContactPhysics`); ``scenarios``: the procedural
tissue; ``fem``: the offline finite-element reference of the depth laws.
"""
