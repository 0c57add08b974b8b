"""Training benchmarks (run by hand): data loader vs training throughput, forward times.

    .venv/bin/python -m bench.bench_training --data STORE_URL [--threads 2] [--json out.json]

Measures on this machine's CPU (and CUDA when present):

* loader samples/s: ``training.data.StoreDataset`` through a DataLoader (batch 128), with 0 and 1..W worker
  processes (whole-shard reads, decode, Z-Compensation, collation), one full pass per setting;
* lite and paper training samples/s: forward + backward + Adam step on real batches from the store
  (batch 128 for lite, ``--paper-batches`` for paper, default 32), after warm-up;
* lite and paper forward time for one 200 x 200 image (median of N), with 1 and ``--threads`` threads.

The loader must deliver at least 3x the lite training throughput so training is compute-bound.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import torch


def _loader_rate(url: str, workers: int, batch: int, max_batches: int | None) -> float:
    from training.data import StoreDataset, make_loader

    ds = StoreDataset([url], "all", shuffle=True, seed=0)
    loader = make_loader(ds, batch, workers)
    n = 0
    it = iter(loader)
    first = next(it)  # exclude worker start-up from the rate
    t0 = time.perf_counter()
    for i, (depth, _) in enumerate(it):
        n += depth.shape[0]
        if max_batches and i + 1 >= max_batches:
            break
    dt = time.perf_counter() - t0
    del first
    return n / dt if n else float("nan")


def _batch(url: str, batch: int) -> tuple[torch.Tensor, torch.Tensor]:
    from training.data import StoreDataset, make_loader

    ds = StoreDataset([url], "all", shuffle=True, seed=0)
    depth, grasp = next(iter(make_loader(ds, batch)))
    while depth.shape[0] < batch:  # small stores: repeat
        depth, grasp = torch.cat([depth, depth])[:batch], torch.cat([grasp, grasp])[:batch]
    return depth, grasp


def _train_rate(arch: str, depth, grasp, steps: int, device: str, **kw) -> float:
    from training.loss import paper_loss
    from training.nets import build_net

    net = build_net(arch, **kw).to(device).train()
    opt = torch.optim.Adam(net.parameters(), lr=1e-4)
    depth, grasp = depth.to(device), grasp.to(device)

    def step():
        loss = paper_loss(net(depth), grasp)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()

    step()
    _sync(device)
    t0 = time.perf_counter()
    for _ in range(steps):
        step()
    _sync(device)
    return steps * depth.shape[0] / (time.perf_counter() - t0)


def _forward_ms(arch: str, reps: int, device: str) -> float:
    from training.nets import build_net

    net = build_net(arch).to(device).eval()
    x = torch.zeros(1, 1, 200, 200, device=device)
    x[..., 60:140, 70:130] = 0.42
    times = []
    with torch.inference_mode():
        for _ in range(3):
            net(x)
        _sync(device)
        for _ in range(reps):
            t0 = time.perf_counter()
            net(x)
            _sync(device)
            times.append((time.perf_counter() - t0) * 1000)
    return statistics.median(times)


def _sync(device: str) -> None:
    if device == "cuda":
        torch.cuda.synchronize()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", required=True, help="sample store URL (e.g. made by depthgrasp generate)")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--workers", type=int, default=2, help="largest DataLoader worker count to try")
    ap.add_argument("--loader-batches", type=int, default=None, help="limit batches per loader pass")
    ap.add_argument("--lite-steps", type=int, default=10)
    ap.add_argument("--paper-steps", type=int, default=3)
    ap.add_argument("--paper-batches", type=int, nargs="+", default=[32])
    ap.add_argument("--skip-paper", action="store_true")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    devices = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])
    res: dict = {"threads": args.threads, "data": args.data, "torch": torch.__version__}
    for w in range(0, args.workers + 1):
        res[f"loader_samples_per_s_w{w}"] = _loader_rate(args.data, w, 128, args.loader_batches)
        print(f"loader workers={w}: {res[f'loader_samples_per_s_w{w}']:.0f} samples/s", flush=True)
    depth128, grasp128 = _batch(args.data, 128)
    for device in devices:
        sfx = "" if device == "cpu" else "_cuda"
        for threads in sorted({1, args.threads}) if device == "cpu" else [args.threads]:
            torch.set_num_threads(threads)
            key = f"{sfx}_t{threads}" if device == "cpu" else sfx
            res[f"lite_forward_ms{key}"] = _forward_ms("lite", 50, device)
            print(
                f"lite forward ({device}, {threads} threads): {res[f'lite_forward_ms{key}']:.2f} ms",
                flush=True,
            )
            if not args.skip_paper:
                res[f"paper_forward_ms{key}"] = _forward_ms("paper", 10, device)
                print(
                    f"paper forward ({device}, {threads} threads): {res[f'paper_forward_ms{key}']:.1f} ms",
                    flush=True,
                )
        torch.set_num_threads(args.threads)
        res[f"lite_train_samples_per_s{sfx}"] = _train_rate(
            "lite", depth128, grasp128, args.lite_steps, device
        )
        print(
            f"lite train ({device}, batch 128): {res[f'lite_train_samples_per_s{sfx}']:.1f} samples/s",
            flush=True,
        )
        if not args.skip_paper:
            for b in args.paper_batches:
                rate = _train_rate("paper", depth128[:b], grasp128[:b], args.paper_steps, device)
                res[f"paper_train_samples_per_s_b{b}{sfx}"] = rate
                print(f"paper train ({device}, batch {b}): {rate:.1f} samples/s", flush=True)
    best_loader = max(v for k, v in res.items() if k.startswith("loader_samples_per_s"))
    res["loader_over_lite_train"] = best_loader / res["lite_train_samples_per_s"]
    res["loader_w0_over_lite_train"] = res["loader_samples_per_s_w0"] / res["lite_train_samples_per_s"]
    print(
        f"loader / lite training: {res['loader_over_lite_train']:.1f}x (best), "
        f"{res['loader_w0_over_lite_train']:.1f}x (in-process loader)"
    )
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(res, fh, indent=2)


if __name__ == "__main__":
    main()
