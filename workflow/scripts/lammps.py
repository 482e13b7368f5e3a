"""Thin wrapper: one configured run as a LAMMPS soft-sphere run (granpost.lammps.run_lammps)."""

import contextlib

from granpost import load_scene
from granpost.lammps import SoftSpheres, run_lammps

sm = snakemake  # noqa: F821
with open(sm.log[0], "w") as log, contextlib.redirect_stderr(log):
    scene = load_scene(sm.params.scene)
    if sm.params.updates:
        scene = scene.with_updates(dict(sm.params.updates))
    soft = SoftSpheres(contact_time=sm.params.contact_time, steps_per_contact=sm.params.steps_per_contact)
    print(run_lammps(scene, sm.output[0], soft=soft, ranks=sm.threads, progress=True, overwrite=True), file=log)
