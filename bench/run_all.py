"""`make bench`: every benchmark in turn; their tables are what docs/PERFORMANCE.md reports."""
import subprocess
import sys

for module in ("bench.pipeline_bench", "bench.memory_stages", "bench.attention_bench", "bench.formats_bench"):
    print(f"\n## {module}\n", flush=True)
    subprocess.run([sys.executable, "-m", module], check=True)
