"""Checks schema/job.schema.json against schema/examples/job-*.json, and that
schema/result.schema.json is a valid 2020-12 schema.

Every job-valid-*.json must validate and every job-invalid-*.json must fail, except the
job-invalid-geometry-*.json examples: their problem lies in the inline scene's geometry,
beyond what a JSON Schema can express, so they must validate and only the job reader
rejects them (tests/io/job_json_test.cpp, JobJson.SchemaExamples). The job schema refers
to scene.schema.json, which is loaded from the same directory.

Usage: check_job_schema.py SCHEMA_DIR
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


def job_validator(schema_dir):
    job = json.loads((schema_dir / "job.schema.json").read_text())
    scene = json.loads((schema_dir / "scene.schema.json").read_text())
    jsonschema.Draft202012Validator.check_schema(job)
    try:
        from referencing import Registry, Resource
    except ImportError:  # jsonschema before 4.18
        resolver = jsonschema.RefResolver("", job, store={"scene.schema.json": scene})
        return jsonschema.Draft202012Validator(job, resolver=resolver)
    registry = Registry().with_resource(
        "scene.schema.json", Resource.from_contents(scene))
    return jsonschema.Draft202012Validator(job, registry=registry)


def main(schema_dir):
    schema_dir = pathlib.Path(schema_dir)
    failures = []
    try:
        result = json.loads((schema_dir / "result.schema.json").read_text())
        jsonschema.Draft202012Validator.check_schema(result)
        print("ok result.schema.json")
    except (OSError, ValueError, jsonschema.SchemaError) as e:
        failures.append(f"result.schema.json: {e}")

    validator = job_validator(schema_dir)
    checked = 0
    for path in sorted((schema_dir / "examples").glob("job-*.json")):
        name = path.name
        if not name.startswith(("job-valid-", "job-invalid-")):
            continue
        errors = list(validator.iter_errors(json.loads(path.read_text())))
        should_pass = name.startswith(("job-valid-", "job-invalid-geometry-"))
        checked += 1
        if should_pass and errors:
            failures.append(f"{name}: rejected: {errors[0].json_path}: {errors[0].message}")
        elif not should_pass and not errors:
            failures.append(f"{name}: accepted, expected a schema error")
        else:
            print(f"ok {name}" +
                  (f" ({errors[0].json_path}: {errors[0].message})" if errors else ""))
    if checked == 0:
        failures.append(f"no job examples found in {schema_dir / 'examples'}")
    for f in failures:
        print("FAIL " + f)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
