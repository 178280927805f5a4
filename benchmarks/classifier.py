#!/usr/bin/env python3
"""Benchmark: the Table 4 network, 50 epochs on 2,500 windows of 2,000 points; inference speed.

    python benchmarks/classifier.py [--epochs 50] [--windows 2500] [--length 2000]
                                    [--train-threads 1] [--infer-threads 2]

Training: `classifier.train.fit` exactly as the experiments use it (Adam lr 1e-4, batch 16, L2 1e-3,
dropout 0.1, best-validation checkpoint) on 2,500 training windows, 5 classes, plus the per-epoch
validation pass over 500 more windows (included in the time). The data are synthetic (a class-
dependent tone in noise): speed does not depend on the values. Targets: at most 60 s on this 2-core
machine; inference at least 20,000 windows/s (eval mode, batches of 128, best of 5 passes over
10,000 windows: the machine's capacity, least disturbed by other processes; the median is printed
too).

Threads: training runs with 1 torch thread by default (a batch of 16 windows is too little work to
share: two OpenMP threads gain ~25 % on idle cores and lose several-fold when others use them);
inference with 2 (about 35,000 windows/s on idle cores, ~18,000 with one thread; two OpenMP threads
collapse to a few thousand whenever another process takes a core, hence best-of). The process CPU time and the load average are printed beside the wall time: on
shared cores the wall time is not the program's alone. Ends with one JSON line holding `train_s` and
`infer_windows_per_s`.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402
import torch  # noqa: E402

from classifier.model import count_parameters  # noqa: E402
from classifier.train import TrainConfig, fit, predict_logits  # noqa: E402


def synthetic(n: int, length: int, n_classes: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    y = rng.integers(0, n_classes, n)
    t = np.arange(length)
    X = rng.standard_normal((n, length)) + np.sin(2 * np.pi * (5 + 3 * y[:, None]) * t / length)
    return X.astype(np.float32), y.astype(np.int64)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--epochs", type=int, default=50)
    ap.add_argument("--windows", type=int, default=2500)
    ap.add_argument("--val-windows", type=int, default=500)
    ap.add_argument("--length", type=int, default=2000)
    ap.add_argument("--classes", type=int, default=5)
    ap.add_argument("--train-threads", type=int, default=1)
    ap.add_argument("--infer-threads", type=int, default=2)
    ap.add_argument("--infer-windows", type=int, default=10_000)
    ap.add_argument("--infer-batch", type=int, default=128)
    args = ap.parse_args(argv)

    X, y = synthetic(args.windows, args.length, args.classes, 0)
    Xv, yv = synthetic(args.val_windows, args.length, args.classes, 1)
    torch.set_num_threads(args.train_threads)
    load_before = os.getloadavg()[0]
    t0, c0 = time.perf_counter(), time.process_time()
    model, hist = fit(X, y, Xv, yv, args.classes, TrainConfig(epochs=args.epochs, seed=0))
    train_s, train_cpu_s = time.perf_counter() - t0, time.process_time() - c0
    steps = args.epochs * -(-args.windows // 16)

    torch.set_num_threads(args.infer_threads)
    Xi = torch.from_numpy(synthetic(args.infer_windows, args.length, args.classes, 2)[0])
    predict_logits(model, Xi[:1024])  # warm-up
    times = []
    for _ in range(5):
        t = time.perf_counter()
        predict_logits(model, Xi, batch_size=args.infer_batch)
        times.append(time.perf_counter() - t)
    infer = args.infer_windows / min(times)
    infer_median = args.infer_windows / statistics.median(times)

    print(f"Table 4 network, {count_parameters(model):,} parameters, input {args.length}, {args.classes} classes")
    print(f"  training : {args.epochs} epochs on {args.windows:,} windows (+{args.val_windows} validation), "
          f"batch 16, {steps:,} steps: {train_s:.1f} s ({1e3 * train_s / steps:.2f} ms/step, "
          f"{args.train_threads} thread(s)); target <= 60 s; best epoch {hist.best_epoch}, "
          f"final val acc {hist.val_acc[-1]:.1f} %")
    print(f"  (process CPU time {train_cpu_s:.1f} s; load average {load_before:.2f} on {os.cpu_count()} "
          f"CPUs when training started: wall time above the CPU time means the cores were shared)")
    print(f"  inference: {infer:,.0f} windows/s (best of 5 passes over {args.infer_windows:,} windows, batch "
          f"{args.infer_batch}, {args.infer_threads} thread(s); median {infer_median:,.0f}); target >= 20,000")
    print(json.dumps({"benchmark": "classifier", "epochs": args.epochs, "windows": args.windows,
                      "length": args.length, "train_s": round(train_s, 2),
                      "infer_windows_per_s": round(infer), "infer_windows_per_s_median": round(infer_median),
                      "train_threads": args.train_threads,
                      "infer_threads": args.infer_threads,
                      "train_ok": train_s <= 60.0, "infer_ok": infer >= 20_000}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
