"""docs/manifest.schema.json describes generated/<name>/manifest.json: every shipped manifest
validates against it, and manifests with a missing required key, a wrong type or an unknown key
are rejected (so a new manifest key needs the schema, its documentation, updated too).

Plain JSON and jsonschema only (no build): this runs in well under a second."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import pytest
from jsonschema import Draft202012Validator

ROOT = Path(__file__).resolve().parent.parent
SCHEMA_PATH = ROOT / "docs" / "manifest.schema.json"
MANIFESTS = sorted((ROOT / "generated").glob("*/manifest.json"))
MODEL_FUNCTIONS = ("mass_matrix", "coriolis", "gravity", "forward_dynamics", "ideal_gains")


def _load(path: Path) -> dict:
    return json.loads(path.read_text(encoding="utf-8"))


@pytest.fixture(scope="module")
def schema() -> dict:
    return _load(SCHEMA_PATH)


@pytest.fixture(scope="module")
def validator(schema) -> Draft202012Validator:
    return Draft202012Validator(schema)


def _errors(validator: Draft202012Validator, data: dict) -> list[tuple[str, str, str]]:
    """``(JSON path, failed keyword, message)`` of every error, sorted by path."""
    found = []
    for error in validator.iter_errors(data):
        message = error.message if len(error.message) <= 300 else error.message[:300] + " ..."
        found.append((error.json_path, str(error.validator), message))
    return sorted(found)


def _report(where: str, errors: list[tuple[str, str, str]]) -> str:
    lines = [f"{where}: {len(errors)} schema error(s) (docs/manifest.schema.json)"]
    lines += [f"  at {path} [{keyword}]: {message}" for path, keyword, message in errors[:40]]
    if len(errors) > 40:
        lines.append(f"  ... and {len(errors) - 40} more")
    return "\n".join(lines)


def test_schema_is_a_valid_draft_2020_12_schema(schema):
    assert schema["$schema"] == "https://json-schema.org/draft/2020-12/schema"
    Draft202012Validator.check_schema(schema)


REFINEMENTS = frozenset(("allOf", "anyOf", "oneOf", "if", "then", "else", "not", "prefixItems"))


def test_every_schema_property_is_documented(schema):
    """The schema is documentation too: each declared key has a description (its own, or that
    of the definition it refers to). Conditional refinements (if/then/else, allOf, not,
    prefixItems) declare no keys and are not walked."""
    defs = schema.get("$defs", {})

    def described(sub: dict) -> bool:
        if "description" in sub:
            return True
        ref = sub.get("$ref", "")
        return ref.startswith("#/$defs/") and "description" in defs.get(ref[len("#/$defs/"):], {})

    missing = []

    def walk(node, where: str) -> None:
        if isinstance(node, dict):
            for key, sub in node.get("properties", {}).items():
                if not described(sub):
                    missing.append(f"{where}/properties/{key}")
            for key, sub in node.items():
                if key not in REFINEMENTS:
                    walk(sub, f"{where}/{key}")
        elif isinstance(node, list):
            for i, sub in enumerate(node):
                walk(sub, f"{where}/{i}")

    walk(schema, "#")
    assert not missing, "schema keys without a description:\n  " + "\n  ".join(missing)


def test_every_generated_folder_has_a_manifest():
    folders = sorted(p for p in (ROOT / "generated").iterdir() if p.is_dir())
    assert folders, "no generated/<name>/ folder to check"
    assert [p.parent for p in MANIFESTS] == folders


@pytest.mark.parametrize("path", MANIFESTS, ids=lambda p: p.parent.name)
def test_shipped_manifest_matches_schema(validator, path):
    data = _load(path)
    errors = _errors(validator, data)
    assert not errors, _report(str(path.relative_to(ROOT)), errors)
    assert data["name"] == path.parent.name, "the manifest's name is its folder's"


# --- the schema rejects what it should --------------------------------------------------------


@pytest.fixture(scope="module")
def base() -> dict:
    """The richest shipped manifest (controller, certificate and, where shipped, sensing)."""
    assert MANIFESTS, "no shipped manifest"
    manifests = [_load(p) for p in MANIFESTS]
    return max(manifests, key=lambda m: (len(m), m["name"]))


@pytest.fixture()
def manifest(base, validator) -> dict:
    """A fresh copy of ``base``, which itself validates (so a rejection is the mutation's)."""
    errors = _errors(validator, base)
    assert not errors, _report(f"base manifest {base['name']!r}", errors)
    return copy.deepcopy(base)


def _fn(m: dict, suffix: str) -> dict:
    return m["functions"][f"{m['name']}_{suffix}"]


def _drop_limits_velocity(m):
    del m["limits"]["velocity"]


def _drop_plausible(m):
    del m["limits"]["plausible"]


def _passed_with_failures(m):
    m["certificate"]["passed"] = True
    m["certificate"]["failures"] = ["requirement fall: ..."]


def _shape_as_strings(m):
    _fn(m, "mass_matrix")["inputs"][0]["shape"] = ["2", "1"]


def _renamed_argument(m):
    _fn(m, "controller_step")["inputs"][1]["name"] = "state"


def _unknown_function(m):
    m["functions"][f"{m['name']}_inverse_dynamics"] = copy.deepcopy(_fn(m, "gravity"))


REJECTED = [
    # (id, mutation, JSON path of the expected error, failed keyword)
    ("missing_required_top_level_key", lambda m: m.pop("dimensions"), "$", "required"),
    ("missing_limits_velocity", _drop_limits_velocity, "$.limits", "required"),
    ("controller_without_plausible_bounds", _drop_plausible, "$.limits", "required"),
    ("wrong_type_dimension", lambda m: m["dimensions"].update(n="2"), "$.dimensions.n", "type"),
    ("wrong_type_certificate_passed", lambda m: m["certificate"].update(passed="yes"),
     "$.certificate.passed", "type"),
    ("wrong_type_shape", _shape_as_strings, None, "type"),
    ("unknown_top_level_key", lambda m: m.update(build_date="2026-01-01"), "$",
     "additionalProperties"),
    ("unknown_limits_key", lambda m: m["limits"].update(torque=[1.0]), "$.limits",
     "additionalProperties"),
    ("unknown_function", _unknown_function, "$.functions", None),
    ("renamed_argument", _renamed_argument, None, "const"),
    ("double_underscore_name", lambda m: m.update(name="cart__pole"), "$.name", "pattern"),
    ("name_too_long", lambda m: m.update(name="a" * 33), "$.name", "maxLength"),
    ("other_generator", lambda m: m["generator"].update(name="other"), "$.generator.name",
     "const"),
    ("passed_certificate_with_failures", _passed_with_failures, "$.certificate.failures",
     "maxItems"),
]


@pytest.mark.parametrize("mutate, path, keyword", [case[1:] for case in REJECTED],
                         ids=[case[0] for case in REJECTED])
def test_schema_rejects(validator, manifest, mutate, path, keyword):
    mutate(manifest)
    errors = _errors(validator, manifest)
    assert errors, "the mutated manifest was accepted"
    matching = [e for e in errors if (path is None or e[0] == path)
                and (keyword is None or e[1] == keyword)]
    assert matching, (f"expected a [{keyword or 'any'}] error at {path or 'any path'}; got:\n"
                      + _report("mutated manifest", errors))


def _without_controller(m: dict) -> dict:
    """A model-only manifest (no lqr/plan/controller): what a design without a reference
    design writes."""
    for key in ("lqr", "plan", "controller", "plant_parameters", "sensing", "certificate"):
        m.pop(key, None)
    m["limits"].pop("plausible", None)
    m["functions"] = {f"{m['name']}_{s}": _fn(m, s) for s in MODEL_FUNCTIONS}
    return m


def test_model_only_manifest_is_accepted(validator, manifest):
    errors = _errors(validator, _without_controller(manifest))
    assert not errors, _report("model-only manifest", errors)


def test_model_only_manifest_with_controller_function_is_rejected(validator, base, manifest):
    m = _without_controller(manifest)
    m["functions"][f"{m['name']}_controller_step"] = copy.deepcopy(_fn(base, "controller_step"))
    assert any(e[0] == "$.functions" for e in _errors(validator, m))
    m = _without_controller(copy.deepcopy(base))
    m["limits"]["plausible"] = copy.deepcopy(base["limits"]["plausible"])
    assert any(e[0] == "$.limits" for e in _errors(validator, m))


def test_certificate_whose_closed_loop_did_not_run_is_accepted(validator, manifest):
    """The record of a certificate refused on its HONN fit (certify.py): no closed loop."""
    cert = manifest["certificate"]
    manifest["certificate"] = {
        "passed": False, "key": cert["key"],
        "failures": ["requirement fit: the HONN fit of v* has a held-out relative RMS of 0.2, "
                     "more than 0.1"],
        "requirements": cert["requirements"], "envelope": cert["envelope"], "paths": 0,
        "fits": {"gains": 0.01, "v": 0.2},
        "closed_loop": "not run: the HONN fit fails its requirement"}
    errors = _errors(validator, manifest)
    assert not errors, _report("certificate without a closed loop", errors)
    manifest["certificate"]["points"] = cert["points"]  # a closed loop that did not run
    assert _errors(validator, manifest)
