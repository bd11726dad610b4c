"""The jinja2 environment: LAMMPS decks are rendered from templates/ (installed as
fibreflow.templates). StrictUndefined: a value the template needs and was not given is an error."""
from __future__ import annotations

import re
from functools import lru_cache
from importlib.resources import files

import jinja2

from .errors import FibreflowError

# a value printed into a deck: printable ASCII without the characters LAMMPS gives a meaning to
# (newline ends a command, & continues it, $ substitutes, quotes group words, # comments)
_SAFE = re.compile(r"[ -~]*")
_UNSAFE = set("$&\"'#;")


class DeckValueError(FibreflowError):
    """A value that could carry a LAMMPS command reached a template."""


def _finalize(v):
    """Every {{ value }} of every template passes here: a string that could end or change a LAMMPS
    command is refused, whatever file it came from (the second guard after validation)."""
    if isinstance(v, str) and (not _SAFE.fullmatch(v) or _UNSAFE & set(v)):
        raise DeckValueError(f"refused to write {v!r} into a LAMMPS deck: it could change the command")
    return v


def _num(v) -> str:
    """Numbers reach LAMMPS as repr() of a float or int: exact, and never a command."""
    if isinstance(v, bool):
        raise TypeError("a boolean is not a LAMMPS number")
    if isinstance(v, int):
        return str(v)
    return repr(float(v))


@lru_cache(maxsize=1)
def environment() -> jinja2.Environment:
    loader = jinja2.FileSystemLoader(str(files("fibreflow.templates")))
    env = jinja2.Environment(loader=loader, undefined=jinja2.StrictUndefined, keep_trailing_newline=True,
                             trim_blocks=True, lstrip_blocks=True, autoescape=False,
                             finalize=_finalize)
    env.filters["num"] = _num
    env.filters["nums"] = lambda vs: " ".join(_num(v) for v in vs)
    return env


def template_names() -> list[str]:
    return sorted(n for n in environment().list_templates() if n.endswith(".lmp.j2"))


def render(template: str, context: dict) -> str:
    return environment().get_template(template).render(**context)


def render_blocks(template: str, context: dict) -> dict[str, str]:
    """Each block of ``template`` rendered on its own (the worker's step files)."""
    t = environment().get_template(template)
    return {name: "".join(block(t.new_context(context))).strip("\n") + "\n" for name, block in t.blocks.items()}
