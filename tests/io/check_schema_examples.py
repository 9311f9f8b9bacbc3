"""Checks schema/scene.schema.json against schema/examples/.

Every valid-*.json must validate and every invalid-*.json must fail, except the
invalid-geometry-*.json examples: their problem (non-planar, self-intersecting, ...) is
beyond what a JSON Schema can express, so they must validate and only the scene reader
rejects them (tests/io/scene_json_test.cpp, SceneJson.SchemaExamples).

Exits 77 (CTest SKIP_RETURN_CODE) when the jsonschema module is missing.
"""
import json
import pathlib
import sys

SKIP = 77

try:
    import jsonschema
except ImportError:
    print("skipped: python3 module jsonschema is not installed (Debian: python3-jsonschema)")
    sys.exit(SKIP)


def main(schema_path, examples_dir):
    schema = json.loads(pathlib.Path(schema_path).read_text())
    jsonschema.Draft202012Validator.check_schema(schema)
    validator = jsonschema.Draft202012Validator(schema)
    failures = []
    checked = 0
    for path in sorted(pathlib.Path(examples_dir).glob("*.json")):
        name = path.name
        if not name.startswith(("valid-", "invalid-")):
            continue
        errors = list(validator.iter_errors(json.loads(path.read_text())))
        should_pass = name.startswith(("valid-", "invalid-geometry-"))
        checked += 1
        if should_pass and errors:
            failures.append(f"{name}: rejected: {errors[0].message}")
        elif not should_pass and not errors:
            failures.append(f"{name}: accepted, expected a schema error")
        else:
            print(f"ok {name}" + (f" ({errors[0].json_path}: {errors[0].message})" if errors else ""))
    if checked == 0:
        failures.append(f"no examples found in {examples_dir}")
    for f in failures:
        print("FAIL " + f)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], sys.argv[2]))
