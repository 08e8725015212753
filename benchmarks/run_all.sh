#!/usr/bin/env bash
# Every benchmark (and the GL-facing tests) in one go, results into DIR (default
# benchmarks/results); used for the GPU runs, where machine time is scarce.
set -u
out=${1:-benchmarks/results}
mkdir -p "$out"
timeout 300 python3 -m pytest -q -p no:cacheprovider --tb=short tests/test_passes.py tests/test_blur.py \
    tests/test_fill_front.py tests/test_vsm.py tests/test_ssao.py tests/test_scheduler.py tests/test_pool.py \
    tests/test_plugins.py tests/test_glare.py tests/test_luminance.py tests/test_throughput.py > "$out/pytest.txt" 2>&1
tail -3 "$out/pytest.txt"
for b in pass_mode scheduler startup fill_front vsm ssao glare luminance; do
    timeout 240 python3 "benchmarks/bench_$b.py" --out "$out" > "$out/$b.log" 2>&1 || { echo "bench_$b failed:"; tail -5 "$out/$b.log"; }
done
timeout 900 python3 benchmarks/bench_throughput.py --out "$out" > "$out/throughput.log" 2>&1 || { echo "bench_throughput failed:"; tail -5 "$out/throughput.log"; }
for patch in mre ssao; do
    timeout 120 python3 -m mre_graph.cli bench "patches/$patch.yaml" --size 1920x1080 --frames 10 -o "$out/bench-$patch" \
        > "$out/bench-$patch.log" 2>&1 || tail -5 "$out/bench-$patch.log"
done
