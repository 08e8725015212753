#!/usr/bin/env bash
# The GPU check, end to end on a bare NVIDIA machine with no network (under 9 minutes):
#   1. unpack the EGL/GL loader packages brought along in .gl/*.deb and install the
#      wheels brought along in .whl/*.whl (both optional: skipped where absent);
#   2. install the checkout (no network, no build isolation);
#   3. run the GL-facing test suite in parallel (pytest-xdist);
#   4. run the short GPU benchmark profile (each command's GPU time, compute raster vs draws, the whole frame,
#      where a camera-only frame's issue time goes,
#      framework overhead, the SSAO fronts, scale, the front pass
#      against its floor and pyrender, sequence throughput, peers) into benchmarks/results/;
#   5. write one log and pack the results, stamped with the commit, into DIR.
#
#   MRE_COMMIT=<hash> benchmarks/gpu_check.sh [DIR]      (DIR default: gpu-check-out)
#
# MRE_GPU_CHECK_ONLY="shaders tests passes visbuffer pipeline issue overhead ssao scale fill_front encode_fold live_edit
#   scheduler startup pass_mode luminance fxaa throughput peers ray"
# picks steps;
# MRE_GPU_CHECK_TESTS="tests/test_visbuffer.py ..." narrows the test step.
# MRE_GPU_CHECK_BUDGET=SECONDS (default 540) bounds the benchmarks: what does not fit is skipped and
# named in the log; MRE_GPU_CHECK_NO_WARMUP=1 leaves out the warm-up a run without tests starts with.
# MRE_WHEELS=DIR installs the wheels of DIR instead of .whl (a second set, e.g. with PyAV or Ray,
# where all of them together are more than one run can bring along; a wheel in parts is joined).
set -u
cd "$(dirname "$0")/.."
out=${1:-gpu-check-out}
mkdir -p "$out" && out=$(cd "$out" && pwd)
log="$out/gpu_check.log"
: > "$log"
stamp=$(mktemp)  # results newer than this are this run's (the log itself is written to all along)
say() { echo "$*" | tee -a "$log"; }
want() { [ -z "${MRE_GPU_CHECK_ONLY:-}" ] || [[ " $MRE_GPU_CHECK_ONLY " == *" $1 "* ]]; }
start=$(date +%s)
elapsed() { echo $(( $(date +%s) - start )); }

# Pass MRE_COMMIT: a tree copied to the device may carry a stale .git, whose HEAD is not the tree's.
# Without it, HEAD counts only where the tracked files are HEAD's; else the stamp says -unchecked.
if [ -z "${MRE_COMMIT:-}" ]; then
    head=$(git rev-parse --short=12 HEAD 2>/dev/null || echo unknown)
    if git diff --quiet HEAD -- 2>/dev/null; then MRE_COMMIT=$head; else MRE_COMMIT=$head-unchecked; fi
fi
export MRE_COMMIT
export PYTHONUNBUFFERED=1
say "gpu_check: commit $MRE_COMMIT, $(date -u +%Y-%m-%dT%H:%M:%SZ)"

# 1. GL loaders and wheels.
if compgen -G ".gl/*.deb" > /dev/null; then
    for f in .gl/*.deb; do dpkg -x "$f" /; done
    ldconfig
fi
vendor=/usr/local/nvidia/share/glvnd/egl_vendor.d/10_nvidia.json
[ -f "$vendor" ] && export __EGL_VENDOR_LIBRARY_FILENAMES=$vendor
wheels=${MRE_WHEELS:-.whl}
# A wheel larger than one run can bring (Ray) comes in parts (split -d): the parts an earlier
# run on the same machine copied to /tmp/parts, and the rest here in $wheels, joined in name order.
joined=()
for part in "$wheels"/*.whl.part-*; do
    [ -e "$part" ] || continue
    name=$(basename "${part%.part-*}")
    [ -f "/tmp/joined/$name" ] && continue
    mkdir -p /tmp/joined
    cat $(for f in /tmp/parts/"$name".part-* "$wheels/$name".part-*; do [ -e "$f" ] && echo "$(basename "$f") $f"; done \
          | sort | cut -d' ' -f2) > "/tmp/joined/$name"
    joined+=("/tmp/joined/$name")
    say "wheels: joined $name from its parts ($(stat -c %s "/tmp/joined/$name") bytes)"
done
mapfile -t found < <(compgen -G "$wheels/*.whl")
if [ $(( ${#found[@]} + ${#joined[@]} )) -gt 0 ]; then
    python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade --target /tmp/site "${found[@]}" "${joined[@]}" \
        >> "$log" 2>&1 || { say "gpu_check: wheel install failed"; exit 1; }
fi
# what an earlier run on the same machine installed there stays usable (a second set of wheels
# adds to the first)
[ -d /tmp/site ] && export PYTHONPATH=/tmp/site${PYTHONPATH:+:$PYTHONPATH}

# 2. The checkout, then the plugin example (its tests are part of the suite).
# Where the build tools are missing (no network for build isolation), the checkout runs from its
# folder: an uninstalled checkout finds its nodes, shaders and patches, and the CLI runs as
# `python -m mre_graph.cli`.
suites="tests examples/plugin/tests"
if ! python3 -m pip install -q --no-index --no-deps --no-build-isolation -e . >> "$log" 2>&1; then
    say "gpu_check: the checkout could not be installed (see the log); running it from its folder"
    export PYTHONPATH=$PWD${PYTHONPATH:+:$PYTHONPATH}
fi
if ! python3 -m pip install -q --no-index --no-deps --no-build-isolation ./examples/plugin >> "$log" 2>&1; then
    say "gpu_check: the plugin example could not be installed: its tests are left out"
    suites="tests"
fi
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader 2>&1 | sed 's/^/gpu: /' | tee -a "$log"
python3 - <<'EOF' 2>&1 | tee -a "$log"
from mre_graph.session import get_gpu
gpu = get_gpu()
print(f"gl: {gpu.renderer} | {gpu.version} | software={gpu.software}")
EOF

# 3. Every compute program compiled, each failure's whole log kept; then the GL tests, in parallel.
if want shaders; then
    python3 benchmarks/gpu_shaders.py > "$out/shaders.txt" 2>&1
    say "shaders: exit $?: $(tail -1 "$out/shaders.txt")"
    grep -A60 '^FAIL' "$out/shaders.txt" | head -300 >> "$log"
fi
rc_tests=skipped
if want tests; then
    workers=$(( $(nproc) < 16 ? $(nproc) : 16 ))
    per_test=""  # one hung test must not take the whole step's time
    python3 -c "import pytest_timeout" 2>/dev/null && per_test="--timeout=100"
    # shellcheck disable=SC2086
    # -p no:benchmark: a pytest-benchmark plugin installed there warns once per worker under xdist
    timeout "${MRE_GPU_CHECK_TEST_LIMIT:-180}" python3 -m pytest -q -p no:cacheprovider -p no:benchmark -n "$workers" $per_test --tb=short -rfE \
        --junitxml="$out/junit.xml" ${MRE_GPU_CHECK_TESTS:-$suites} > "$out/pytest.txt" 2>&1
    rc_tests=$?
    tail -40 "$out/pytest.txt" >> "$log"
    say "tests: exit $rc_tests at $(elapsed) s: $(tail -1 "$out/pytest.txt")"
fi

# 4. The short GPU benchmark profile, inside the run's budget (MRE_GPU_CHECK_BUDGET seconds from
# the start, default 540: a command on the lent machines is stopped at 600 s, and what was cut off
# would come back without its results): each benchmark's limit is cut to what is left, and one
# that has no time left is skipped and named in the log, to be run by a second call.
results=benchmarks/results
budget=${MRE_GPU_CHECK_BUDGET:-540}
clocks() {  # the GPU's clocks beside each figure: a GPU that idled runs its first work slowly
    nvidia-smi --query-gpu=clocks.sm,clocks.mem,temperature.gpu,power.draw --format=csv,noheader 2>/dev/null \
        | sed 's/^/clocks (sm, mem, temperature, power): /' >> "$log"
}
if ! want tests && [ -z "${MRE_GPU_CHECK_NO_WARMUP:-}" ]; then
    # without the test step nothing has run on the GPU yet: ten seconds of compute work first, so
    # that the first benchmark does not time a GPU coming out of idle
    python3 - <<'WARM' >> "$log" 2>&1
import time
import moderngl
ctx = moderngl.create_standalone_context(backend="egl", require=430)
program = ctx.compute_shader("""#version 430
layout(local_size_x = 256) in;
layout(std430, binding = 0) buffer B { float v[]; };
void main() { uint i = gl_GlobalInvocationID.x; float x = v[i]; for (int k = 0; k < 256; k++) x = x * 1.0001 + 0.5; v[i] = x; }""")
buffer = ctx.buffer(reserve=4 * 256 * 65536)
buffer.bind_to_storage_buffer(0)
end = time.perf_counter() + 10.0
while time.perf_counter() < end:
    program.run(65536)
    ctx.finish()
print("warm-up: 10 s of compute work before the benchmarks")
WARM
fi
bench() {
    local name=$1 limit=$2; shift 2
    want "$name" || return 0
    local left=$(( budget - $(elapsed) ))
    if [ "$left" -le 5 ]; then
        say "bench_$name: skipped: the run's budget of $budget s is spent (run it in a second call)"
        return 0
    fi
    if [ "$left" -lt "$limit" ]; then
        say "bench_$name: its limit cut from $limit to $left s by the run's budget"
        limit=$left
    fi
    clocks
    local t0; t0=$(date +%s)
    timeout "$limit" python3 "benchmarks/bench_$name.py" "$@" --out "$results" > "$out/bench_$name.log" 2>&1
    local rc=$?
    say "bench_$name: exit $rc in $(( $(date +%s) - t0 )) s"
    [ $rc -eq 0 ] || tail -15 "$out/bench_$name.log" | tee -a "$log"
}
bench passes 60 --size 1920x1080 --repeats 5
bench visbuffer 100 --sizes 1920x1080 --scenes demo,100k,1m,objects8,objects32,objects128 --repeats 10 --no-accuracy
bench pipeline 90 --sizes 512x512,1920x1080,3840x2160 --repeats 10
bench issue 60 --size 1920x1080 --frames 60
bench overhead 60 --sizes 512x512,1920x1080,3840x2160 --repeats 3 --blocks 2
bench ssao 300 --repeats 10 --rays 256 --highq-sizes 1920x1080
bench scale 120 --objects 100,1000,4000,10000 --instances 10000,100000 --triangles 1300000 --size 1920x1080 --repeats 5
bench fill_front 90 --sizes 1920x1080 --repeats 15
bench encode_fold 60 --sizes 1920x1080,3840x2160 --repeats 20
bench live_edit 60 --size 640x360 --repeats 15 --previews-only  # no Chromium there: the previews' share only
# the scheduler, start-up and single-pass benchmarks (each well under a minute)
bench scheduler 60
bench startup 90 --repeats 5
bench pass_mode 90 --repeats 10
bench luminance 90 --repeats 10
bench fxaa 90 --repeats 5
# the long ones last (a second run can take them: MRE_GPU_CHECK_ONLY="throughput peers")
bench throughput 200 --frames 12 --repeats 1 --cases orbit,gbuffer
bench peers 200 --timing-sizes 1920x1080 --repeats 5
# Ray: several actors sharing the one GPU against one process (needs the Ray wheel: see above)
bench ray 420 --size 1280x720 --frames 240 --workers 1,2,4 --repeats 1

# 5. Results, stamped with the commit (the harness writes it into every file).
# Only what this run wrote (newer than its log, made at the start).
# The benchmark logs travel inside the archive too (few files come back from a run).
mkdir -p "$out/logs" && mv "$out"/bench_*.log "$out/logs/" 2>/dev/null
# the logs name files relative to the checkout and the interpreter, not by that machine's paths
prefix=$(python3 -c 'import sys; print(sys.prefix)')
for f in "$log" "$out"/pytest.txt "$out"/logs/*.log; do
    [ -f "$f" ] && sed -i -e "s|$PWD/||g" -e "s|$prefix/|<python>/|g" "$f"
done
(cd "$results" && find . -maxdepth 1 -type f -newer "$stamp" -name '*gpu-*' -print0 \
    | tar czf "$out/results.tar.gz" --null -T - -C "$out" logs) 2>> "$log"
rm -rf "$out/logs"
say "gpu_check: done in $(elapsed) s (tests: $rc_tests)"
[ "$rc_tests" = 0 ] || [ "$rc_tests" = skipped ]
