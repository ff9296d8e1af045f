"""The training progress display: in place on a terminal, plain lines in a log file."""
import io

import torch

from model.network import NetworkConfig, VirtualPointNet
from model.progress import Progress, clock_text
from model.training import TrainConfig, network_sample, train_network
from tests.test_training import PIPELINE, small_sample


class FakeClock:
    def __init__(self):
        self.now = 1000.0

    def __call__(self):
        return self.now


def test_clock_text():
    assert clock_text(5) == "0:05" and clock_text(545) == "9:05" and clock_text(3723) == "1:02:03"


def test_a_terminal_gets_one_line_rewritten_in_place():
    stream, clock = io.StringIO(), FakeClock()
    progress = Progress(stream, tty=True, min_interval=0.0, clock=clock, width=200)
    progress.start("network", 200)
    for step in range(1, 101):
        clock.now += 0.5
        progress.update(step, loss=0.25)
    progress.report({"step": 100, "loss": 0.2, "precision": 0.8, "recall": 0.7, "f1": 0.75})
    text = stream.getvalue()
    assert "\n" not in text and text.count("\r") >= 100
    last = text.split("\r")[-1]
    for part in ("network", "100/200", "50%", "[0:50<0:50]", "loss 0.2000",
                 "val P 0.800 R 0.700 F1 0.750", "best F1 0.750 @100"):
        assert part in last, (part, last)
    # A message clears the bar, takes a line of its own, and the bar comes back below it.
    progress.message("resumed from step 100")
    after = stream.getvalue()[len(text):]
    cleared, message, bar = after.split("\r", 2)[1], *after.split("\r", 2)[2].split("\n")
    assert cleared.strip() == "" and len(cleared) >= len(last.rstrip())
    assert message == "resumed from step 100" and bar.startswith("\rnetwork  100/200")
    progress.finish()
    assert stream.getvalue().endswith("\n")
    # Never wider than the terminal: a wrapped line cannot be rewritten in place.
    narrow = io.StringIO()
    bar = Progress(narrow, tty=True, width=40)
    bar.start("network", 200)
    bar.report({"step": 100, "loss": 0.2, "precision": 0.8, "recall": 0.7, "f1": 0.75})
    assert max(len(part) for part in narrow.getvalue().split("\r")) <= 40


def test_a_log_file_gets_one_plain_line_per_interval():
    stream, clock = io.StringIO(), FakeClock()
    progress = Progress(stream, tty=False, clock=clock)
    progress.start("network", 30)
    best = [0.5, 0.7, 0.6]
    for step in range(1, 31):
        clock.now += 1.0
        progress.update(step, loss=0.1)
        if step % 10 == 0:
            progress.report({"step": step, "loss": 0.1, "precision": 0.5, "recall": 0.5, "f1": best[step // 10 - 1]})
    progress.finish()
    lines = stream.getvalue().splitlines()
    assert "\r" not in stream.getvalue() and len(lines) == 3
    assert lines[0].startswith("network  10/30") and "[0:10<0:20]" in lines[0]
    assert "F1 0.600" in lines[2] and "best F1 0.700 @20" in lines[2]
    # `every` gives a stage without reports its lines: ten of them, not one per scan.
    stream.truncate(0), stream.seek(0)
    progress.start("preparing", 100, every=10)
    for i in range(1, 101):
        progress.update(i)
    assert len(stream.getvalue().splitlines()) == 10


def test_train_network_drives_the_progress_and_the_record(tmp_path):
    torch.manual_seed(0)
    full = small_sample()
    stream, entries, messages = io.StringIO(), [], []
    config = TrainConfig(steps=2, lr=3e-3, validate_every=1, checkpoint_every=100)
    history = train_network(VirtualPointNet(NetworkConfig.preset("cpu")), [network_sample(full)], [full], PIPELINE,
                            config, tmp_path / "s.ckpt", log=messages.append,
                            progress=Progress(stream, tty=False), record=entries.append)
    assert entries == history and len(history) == 2
    # The JSON lines went to `record`, not to `log`: the log keeps the human messages.
    assert not any(m.startswith("{") for m in messages)
    lines = stream.getvalue().splitlines()
    assert [line.split()[1] for line in lines] == ["1/2", "2/2"]
    assert all(" F1 " in line and "loss" in line for line in lines)
