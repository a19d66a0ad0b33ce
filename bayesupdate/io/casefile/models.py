"""The model of a case: a built-in example, a matrix case or a bulk data deck.

``[[parameter]]`` entries select, rename, re-prior or add the parameters of the
source (format: :mod:`bayesupdate.io.casefile`); ``prior`` kinds are checked
here too.  :func:`bulk_parameter_specs` gives a bulk data case's card fields
back, to write the deck updated.
"""

from __future__ import annotations

import tomllib
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

from ...estimate.stages import (
    BDF_PARAMETER_KEYS,
    BDF_SUFFIXES,
    EXAMPLE_PARAMETER_KEYS,
    MATRIX_PARAMETER_KEYS,
    BadCase,
)
from ...fem.dofs import ModelError
from ...fem.parametric import Parameter, ParametricModel
from ...fem.prior import PRIOR_KINDS, check_prior
from ...measured.modes import TestModes
from .checks import as_int, as_number, as_positive, as_str, as_table, check_keys, resolve_path

__all__ = ["bulk_parameter_specs", "prior_kinds", "source_model"]


def _entries(doc: dict, allowed: Sequence[str]) -> list[tuple[str, dict, str]] | None:
    if "parameter" not in doc:
        return None
    raw = doc["parameter"]
    if not isinstance(raw, list) or not raw or not all(isinstance(e, dict) for e in raw):
        raise BadCase("'parameter' must be an array of tables ([[parameter]])")
    out = []
    names: set[str] = set()
    for i, e in enumerate(raw, start=1):
        where = f"[[parameter]] {i}"
        check_keys(e, allowed, where)
        if "name" not in e:
            raise BadCase(f"{where}: missing key 'name'")
        name = as_str(e["name"], f"{where} name")
        if name in names:
            raise BadCase(f"{where}: parameter name {name!r} is used twice")
        names.add(name)
        where = f"{where} ({name!r})"
        for key in ("prior_cov", "initial"):
            if key in e:
                (as_positive if key == "prior_cov" else as_number)(e[key], f"{where} {key}")
        if "initial" in e and e["initial"] == 0:
            raise BadCase(f"{where} initial = 0; a multiplier must be non-zero")
        if "description" in e and not isinstance(e["description"], str):
            raise BadCase(f"{where} description must be a string")
        if "prior" in e and e["prior"] not in PRIOR_KINDS:
            raise BadCase(f"{where} prior = {e['prior']!r}: use one of {', '.join(PRIOR_KINDS)}")
        out.append((name, e, where))
    return out


def _example_model(doc: dict) -> tuple[ParametricModel, str, list[str]]:
    """The example's model with the case's parameters, its source, the example's own names."""
    from ...fem.examples import EXAMPLES, example

    name = as_str(doc["example"], "example")
    if name not in EXAMPLES:
        raise BadCase(f"example = {name!r} is not a built-in example (use one of "
                   f"{', '.join(EXAMPLES)})")
    options = as_table(doc.get("example_options", {}), "[example_options]")
    try:
        model = example(name, **options)
    except TypeError as err:
        raise BadCase(f"[example_options] do not fit example {name!r} ({err})") from None
    entries = _entries(doc, EXAMPLE_PARAMETER_KEYS)
    original = {q.name: q for q in model.parameters}
    if entries is None:
        return model.assemble(), f"example {name}", list(original)
    model.parameters = []
    used: set[str] = set()
    for pname, e, where in entries:
        try:
            if "property" in e:
                if "parameter" in e:
                    raise BadCase(f"{where}: give 'parameter' (an existing one) or 'property' "
                               "(a new one), not both")
                prop = as_str(e["property"], f"{where} property")
                elements = e.get("elements", [])
                if not isinstance(elements, list) or not all(
                        isinstance(x, int) and not isinstance(x, bool) for x in elements):
                    raise BadCase(f"{where} elements must be a list of element ids")
                group = as_str(e["group"], f"{where} group") if "group" in e else ""
                if bool(elements) == bool(group):
                    raise BadCase(f"{where}: a new parameter needs 'group' or 'elements' (one "
                               "of them)")
                model.add_parameter(pname, prop, elements=elements, group=group,
                                    initial=float(e.get("initial", 1.0)),
                                    prior_cov=e.get("prior_cov"),
                                    description=e.get("description", ""))
            else:
                for key in ("group", "elements"):
                    if key in e:
                        raise BadCase(f"{where}: {key!r} needs 'property' (a new parameter)")
                src = as_str(e.get("parameter", pname), f"{where} parameter")
                if src not in original:
                    raise BadCase(f"{where}: {src!r} is not a parameter of example {name!r} "
                               f"(it has {', '.join(original)}); give 'property' and 'group' "
                               "for a new one")
                if src in used:
                    raise BadCase(f"{where}: example parameter {src!r} is selected twice")
                used.add(src)
                q = original[src]
                model.add_parameter(pname, q.prop, elements=q.elements, group=q.group,
                                    initial=float(e.get("initial", q.initial)),
                                    prior_cov=e.get("prior_cov", q.prior_cov),
                                    description=e.get("description", q.description))
        except ModelError as err:
            raise BadCase(f"{where}: {err}") from None
    held = [q for n, q in original.items() if n not in used and q.initial != 1.0]
    for q in held:
        try:
            model.add_parameter(q.name, q.prop, elements=q.elements, group=q.group,
                                initial=q.initial)
        except ModelError as err:
            raise BadCase(f"[[parameter]]: example parameter {q.name!r} (held at its initial "
                       f"value {q.initial}) conflicts: {err}") from None
    try:
        pm = model.assemble()
    except ModelError as err:
        raise BadCase(f"[[parameter]]: {err}") from None
    if held:
        pm = pm.fixed({q.name: q.initial for q in held})
    return pm, f"example {name}", list(original)


def source_model(doc: dict, base: Path, kind: str
                 ) -> tuple[ParametricModel, str, list[str], TestModes | None]:
    """The case's model from its one source key (``kind``), relative to ``base``.

    Returns
    -------
    (ParametricModel, str, list of str, TestModes or None)
        The model with the case's parameters, its source (for the report), the
        source's own parameter names (held ones included) and the matrix case's
        default test data (None for the other sources).
    """
    default_test = None
    source_names: list[str] = []  # the source's own parameters, held ones included
    if kind == "example":
        model, model_source, source_names = _example_model(doc)
    elif kind == "matrices":
        from ..matrixcase import read_matrix_case

        root = resolve_path(base, doc["matrices"], "matrices")
        if not root.is_dir():
            raise BadCase(f"matrices = {doc['matrices']!r}: no such directory ({root})")
        case = read_matrix_case(root)
        model = _select_parameters(case.model, _entries(doc, MATRIX_PARAMETER_KEYS))
        default_test, model_source = case.test, str(root)
        source_names = list(case.model.names)
    else:
        file = resolve_path(base, doc["model"], "model")
        if file.suffix.lower() not in BDF_SUFFIXES:
            raise BadCase(f"model = {doc['model']!r}: expected a NASTRAN bulk data file "
                       f"({', '.join(BDF_SUFFIXES)}); use example = or matrices = otherwise")
        if not file.is_file():
            raise BadCase(f"model = {doc['model']!r}: file not found ({file})")
        model, model_source = _bdf_model(file, doc), str(file)
    return model, model_source, source_names, default_test


def _select_parameters(pm: ParametricModel, entries) -> ParametricModel:
    """Select, rename and re-prior the parameters of an existing ParametricModel."""
    if entries is None:
        return pm
    chosen: dict[str, Parameter] = {}
    for pname, e, where in entries:
        src = as_str(e.get("parameter", pname), f"{where} parameter")
        if src not in pm.names:
            raise BadCase(f"{where}: {src!r} names no parameter of the matrix case (it has "
                       f"{', '.join(pm.names)})")
        if src in chosen:
            raise BadCase(f"{where}: parameter {src!r} is selected twice")
        q = pm.parameters[pm.names.index(src)]
        chosen[src] = Parameter(pname, float(e.get("initial", q.initial)),
                                e.get("prior_cov", q.prior_cov),
                                e.get("description", q.description), q.positive)
    held = {q.name: q.initial for q in pm.parameters if q.name not in chosen}
    sub = pm.fixed(held) if held else pm
    return sub.with_parameters([chosen[q.name] for q in sub.parameters])


def _bdf_model(path: Path, doc: dict) -> ParametricModel:
    entries = _entries(doc, BDF_PARAMETER_KEYS)
    if entries is None:
        raise BadCase(f"model = {doc['model']!r}: a bulk data model needs [[parameter]] entries "
                   "(name, card, id, field)")
    specs = []
    for _name, e, where in entries:
        for key in ("card", "id", "field"):
            if key not in e:
                raise BadCase(f"{where}: missing key {key!r} (bulk data parameters need name, "
                           "card, id, field)")
        as_str(e["card"], f"{where} card")
        as_int(e["id"], f"{where} id")
        if not (isinstance(e["field"], str) and e["field"].strip()) and not (
                isinstance(e["field"], int) and not isinstance(e["field"], bool)):
            raise BadCase(f"{where} field = {e['field']!r} must be a field name or number")
        specs.append(dict(e))
    from ..nastran import read_bdf_model  # lazily, as every reader
    from ..nastran.read import check_has_mass

    out = read_bdf_model(path, parameters=specs)
    model = out.assemble() if hasattr(out, "assemble") else out
    check_has_mass(model, path)
    return model


def prior_kinds(model: ParametricModel, doc: dict) -> ParametricModel:
    """The model with each ``[[parameter]]``'s ``prior`` kind (default ``normal``), checked."""
    kinds = {e["name"]: e["prior"] for e in doc.get("parameter", []) if "prior" in e}
    if not kinds:
        return model
    params = [replace(q, prior=kinds.get(q.name, q.prior)) for q in model.parameters]
    for q in params:
        try:
            check_prior(q.name, q.prior, float(q.initial), q.prior_cov)
        except ValueError as err:
            raise BadCase(f"[[parameter]] {err}") from None
    return model.with_parameters(params)


def bulk_parameter_specs(spec) -> tuple[Path, list[dict]] | None:
    """The NASTRAN deck of a case and its ``[[parameter]]`` card fields, to write it updated.

    Parameters
    ----------
    spec : CaseSpec

    Returns
    -------
    (Path, list of dict) or None
        The deck and one ``{"name", "card", "id", "field"}`` per parameter; ``None`` for a
        case whose model is not a bulk data file.
    """
    if spec.kind != "toml" or Path(spec.model_source).suffix.lower() not in BDF_SUFFIXES:
        return None
    doc = tomllib.loads(Path(spec.path).read_text(encoding="utf-8"))
    entries = doc.get("parameter") or []
    if not entries:
        return None
    return Path(spec.model_source), [{k: e[k] for k in ("name", "card", "id", "field")}
                                     for e in entries]

