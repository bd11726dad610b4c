# The LAMMPS deck templates, installed as the package fibreflow.templates.
