"""Regenerate ``ovito.xyz``: an extended XYZ file written by OVITO's own exporter (``pip install ovito``;
run from this folder). Made with OVITO 3.17.2. The particles are numpy's ``default_rng(3)`` draws, so the
test (tests/io/test_xyz.py) recomputes them without OVITO: 50 particles, Origin and cell (-0.5, -1, 0.25)
+ (2, 3, 4), pbc T F T, ids 100..149, types 'steel' (every third particle) and 'glass', Timestep 2000.
"""

import os

import numpy as np
from ovito.data import DataCollection, ParticleType
from ovito.io import export_file
from ovito.pipeline import Pipeline, StaticSource

HERE = os.path.dirname(os.path.abspath(__file__))


def particles():
    """The positions and velocities written (also what the test compares against)."""
    rng = np.random.default_rng(3)
    return rng.uniform(0, 1, (50, 3)), rng.normal(0, 1, (50, 3))


def main():
    pos, vel = particles()
    data = DataCollection()
    data.create_cell(np.array([[2.0, 0, 0, -0.5], [0, 3.0, 0, -1.0], [0, 0, 4.0, 0.25]]), pbc=(True, False, True))
    p = data.create_particles(count=50)
    p.create_property("Position", data=pos)
    p.create_property("Velocity", data=vel)
    p.create_property("Radius", data=np.full(50, 0.01))
    p.create_property("Particle Identifier", data=np.arange(100, 150))
    t = p.create_property("Particle Type", data=np.where(np.arange(50) % 3 == 0, 2, 1))
    t.types.append(ParticleType(id=1, name="glass"))
    t.types.append(ParticleType(id=2, name="steel"))
    data.attributes["Timestep"] = 2000
    export_file(Pipeline(source=StaticSource(data=data)), os.path.join(HERE, "ovito.xyz"), "xyz",
                attributes=["Timestep"],
                columns=["Particle Identifier", "Particle Type", "Position", "Velocity", "Radius"])


if __name__ == "__main__":
    main()
