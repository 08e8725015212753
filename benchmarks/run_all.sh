#!/usr/bin/env bash
# Regenerate benchmarks/BENCHMARKS.md: every benchmark on this machine (results into DIR,
# default benchmarks/results), then the report from all the results there (the other
# machines' included). On a software rasteriser (Mesa llvmpipe) the scripts run a lighter
# profile (about 35 minutes on 2 cores; the whole pipeline up to 4K and the SSAO fronts take 6 to 7
# minutes each, hence the 480 s limit); on a GPU the full one.
#   benchmarks/run_all.sh [DIR]
# MRE_BENCH_TESTS=1 runs the GL tests first; MRE_BENCH_ONLY="fog dof" runs only those
# benchmarks; MRE_BENCH_LIMIT sets each one's time limit in seconds.
set -u
cd "$(dirname "$0")/.."
out=${1:-benchmarks/results}
mkdir -p "$out"
software=$(python3 -c "from mre_graph.session import get_gpu; print(int(get_gpu().software))")
if [ "${MRE_BENCH_TESTS:-0}" = 1 ]; then
    timeout "${MRE_BENCH_LIMIT:-600}" python3 -m pytest -q -p no:cacheprovider --tb=short tests/test_passes.py tests/test_blur.py \
        tests/test_fill_front.py tests/test_vsm.py tests/test_ssao.py tests/test_engine.py tests/test_glare.py \
        tests/test_luminance.py tests/test_tonemap.py tests/test_fxaa.py tests/test_dof.py tests/test_fog.py tests/test_visbuffer.py \
        tests/test_throughput.py \
        > "$out/pytest.txt" 2>&1
    tail -3 "$out/pytest.txt"
fi
if [ "$software" = 1 ]; then
    runs=(
        "scheduler" "startup --repeats 3" "pass_mode --repeats 5 --sizes 512x512,1920x1080"
        "pipeline --sizes 512x512,1920x1080,3840x2160 --repeats 3" "issue --size 640x360 --frames 30"
        "overhead --sizes 512x512,1920x1080 --repeats 3 --blocks 2" "passes --size 640x360 --repeats 3"
        "fill_front --repeats 5 --sizes 512x512,1920x1080"
        "vsm --sizes 256,512,1024,2048 --radii 0,2,4 --repeats 5 --face-sizes 256,512"
        "ssao --repeats 7 --rays 256" "dof --repeats 7 --ref-samples 256" "glare --repeats 7"
        "luminance --sizes 640x360,1920x1080 --repeats 5" "fxaa --repeats 5" "fog --repeats 5"
        "tonemap --repeats 5" "encode_fold --repeats 5" "peers" "throughput --frames 8 --repeats 2 --scene-frames 2 --scene-repeats 1" "ray --repeats 1" "visbuffer --sizes 1920x1080 --scenes demo,100k --repeats 2"
        "scale --triangles 10000,100000,1000000,1300000,10000000"
        "validate" "live_edit"
    )
    limit=480
else
    runs=(
        "scheduler" "startup" "pass_mode" "pipeline" "issue" "overhead --sizes 512x512,1920x1080,3840x2160" "passes"
        "fill_front" "vsm" "ssao --highq-sizes 1280x720,1920x1080" "dof" "glare" "luminance" "fxaa" "fog"
        "tonemap" "encode_fold" "peers" "throughput" "visbuffer" "ray"
    )
    limit=300
fi
limit=${MRE_BENCH_LIMIT:-$limit}
for run in "${runs[@]}"; do
    name=${run%% *}
    args=${run#"$name"}
    if [ -n "${MRE_BENCH_ONLY:-}" ] && [[ " $MRE_BENCH_ONLY " != *" $name "* ]]; then continue; fi
    script="benchmarks/bench_$name.py"
    [ -f "$script" ] || { echo "bench_$name: not in this tree, skipped"; continue; }
    start=$(date +%s)
    # shellcheck disable=SC2086
    timeout "$limit" python3 "$script" $args --out "$out" > "$out/$name.log" 2>&1
    rc=$?
    echo "bench_$name: exit $rc in $(( $(date +%s) - start )) s"
    [ $rc -eq 0 ] || tail -5 "$out/$name.log"
done
python3 benchmarks/report.py --results "$out" --out benchmarks/BENCHMARKS.md
