#!/bin/sh
# hil nmea check on every capture of a corpus directory (default: ../shared/nmea-corpus): each must
# exit 0 with its JSON object on the last line and nothing on stderr (no traceback).
# Usage: tests/bench/nmea_check_corpus.sh [DIR]   (PY=python interpreter, default python3)
dir=${1:-../shared/nmea-corpus}
py=${PY:-python3}
failed=0
total=0
for capture in "$dir"/*.nmea; do
    total=$((total + 1))
    out=$("$py" -m hil.cli nmea check "$capture" --json 2>/tmp/nmea-check-stderr)
    rc=$?
    if [ $rc -ne 0 ] || [ -s /tmp/nmea-check-stderr ] || ! printf '%s' "$out" | tail -n 1 | "$py" -c "import json,sys; json.loads(sys.stdin.read())"; then
        echo "FAIL $capture (exit $rc)"; cat /tmp/nmea-check-stderr
        failed=$((failed + 1))
    else
        printf '%s\n' "$out" | tail -n 1 | "$py" -c "import json,sys; r=json.load(sys.stdin); s=r['samples']; print(f\"ok {sys.argv[1]}: {r['lines']} lines, {s['fix']} fixes, {s['heading']} headings\")" "$(basename "$capture")"
    fi
done
echo "$total captures, $failed failed"
[ $failed -eq 0 ]
