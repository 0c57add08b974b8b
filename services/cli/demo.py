"""`depthgrasp demo`: the whole pipeline on this machine, each step a call into the library.

1. the object catalogue and the hands (PNG of each hand);
2. analytic grasp planning on a built-in object (PNG like the paper's Fig. 2);
3. a small sharded sample store (verify + preview PNG like Fig. 3);
4. a short `lite` training run on it, registered in the model registry;
5. Table I on built-in objects that no shipped model was trained on, with the served model;
6. `POST /grasp` against a real uvicorn server with a freshly rendered depth PNG.

Everything lands under ``DEPTHGRASP_HOME/demo``.
"""

from __future__ import annotations

import socket
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from services.cli.common import console

if TYPE_CHECKING:
    from shared.hands import Hand
    from shared.objects.catalogue import Catalogue
    from shared.objects.model import ObjectModel

DEMO_OBJECTS = "rnd-900,rnd-901,rnd-902,pb-duck"
# in no shipped training set: the bundled regression network saw rnd-000..080, the bundled quality network
# rnd-100..390 and rnd-600..999 (training/pretrained/README.md)
EVAL_OBJECTS = "rnd-090,rnd-091,rnd-092"
QUERY_OBJECT = "rnd-093"


def _step(title: str) -> float:
    console.rule(f"[bold]{title}")
    return time.perf_counter()


def _done(t0: float) -> None:
    console.print(f"[dim]({time.perf_counter() - t0:.1f} s)[/]")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def run_demo(out: Path, samples_per_object: int, epochs: int, eval_samples: int, robust_n: int,
             serve: bool) -> None:
    """The six steps of the module doc, each timed; pictures and the store land in ``out``."""
    from shared.hands import load_hand
    from shared.objects.catalogue import Catalogue

    out.mkdir(parents=True, exist_ok=True)
    catalogue = Catalogue()

    t0 = _step("1. objects and hands")
    _show_objects_and_hands(catalogue, out)
    _done(t0)

    panda = load_hand("panda")
    t0 = _step("2. analytic grasp planning (pb-duck, panda, approach planner)")
    _plan_duck(catalogue, panda, out)
    _done(t0)

    t0 = _step("3. sample store (render, select label, write shards)")
    url = _make_store(out, samples_per_object)
    _done(t0)

    t0 = _step(f"4. training a lite network for {epochs} epochs")
    from training.config import TrainConfig
    from training.train import train

    result = train(TrainConfig(data=(url,), arch="lite", epochs=epochs, batch_size=32, seed=0))
    console.print(f"model {result.model_id}: " + ", ".join(f"{k} {v:.3g}" for k, v in result.metrics.items()))
    _done(t0)

    t0 = _step("5. Table I on objects no model was trained on: served policy, the network trained here, "
               "the mean grasp")
    _compare_with_mean(catalogue, panda, url, result, eval_samples, robust_n)
    _done(t0)

    if serve:
        t0 = _step("6. POST /grasp against a running server")
        _serve_and_query(out, catalogue.load(QUERY_OBJECT))
        _done(t0)
    console.print(f"[bold green]demo finished[/]; pictures in {out}")


def _show_objects_and_hands(catalogue: Catalogue, out: Path) -> None:
    """Step 1: the catalogue's objects by split, and a picture of every hand (``hand_NAME.png``)."""
    from shared.hands import list_hands, load_hand
    from shared.hands.render import draw_hand_png

    entries = catalogue.entries()
    by_split: dict[str, int] = {}
    for e in entries:
        by_split[e.split] = by_split.get(e.split, 0) + 1
    console.print(f"{len(entries)} catalogue objects by split: {by_split}")
    for name in list_hands():
        hand = load_hand(name)
        png = draw_hand_png(hand, out / f"hand_{name}.png")
        joints = len(hand.closing_joints)
        console.print(f"hand {name}: {hand.num_fingers} fingers, {joints} closing joints -> {png}")


def _plan_duck(catalogue: Catalogue, panda: Hand, out: Path) -> None:
    """Step 2: 50 force-closure grasps of pb-duck for the panda, drawn to ``plan_duck.png``."""
    import numpy as np

    from services.cli.progress import CountProgress
    from shared.grasping.cache import planned_grasps
    from shared.grasping.plot import plot_grasps

    duck = catalogue.load("pb-duck")
    with CountProgress("planning pb-duck", "grasps", transient=True) as bar:
        grasps = planned_grasps(duck, panda, planner="approach", count=50, seed=0, progress=bar)
    plot_grasps(duck, grasps, out / "plan_duck.png", title="pb-duck: panda grasps", hand=panda)
    q = np.array([g.quality_normalized for g in grasps])
    console.print(f"{len(grasps)} force-closure grasps, normalised quality mean {q.mean():.3f} "
                  f"-> {out / 'plan_duck.png'}")


def _make_store(out: Path, samples_per_object: int) -> str:
    """Step 3: a sample store of :data:`DEMO_OBJECTS` in ``out/store`` (2 workers), verified and previewed
    (``store_preview.png``). Returns its URL."""
    from services.cli.progress import GenerationProgress
    from shared.generation.local import generate_local
    from shared.generation.spec import DatasetSpec
    from shared.store.preview import render_preview
    from shared.store.reader import SampleStore
    from shared.store.verify import verify_store

    url = str(out / "store")
    spec = DatasetSpec(objects=DEMO_OBJECTS, samples_per_object=samples_per_object, hand="panda",
                       planner="approach", grasps_per_object=50, shard_size=64, seed=0)
    with GenerationProgress() as bar:
        summary = generate_local(spec, url, workers=2, progress=bar)
    report = verify_store(url)
    render_preview(SampleStore(url), out / "store_preview.png", count=12)
    console.print(f"{summary['num_samples']} samples in {summary['num_shards']} shards, "
                  f"verify ok={report.ok} -> {out / 'store_preview.png'}")
    return url


def _compare_with_mean(catalogue, hand, store_url: str, result, eval_samples: int, robust_n: int) -> None:
    """Table I of the served policy, the network trained in step 4 and the mean-grasp baseline (the mean
    label of the demo's store) on the same views of :data:`EVAL_OBJECTS`, and a plain sentence."""
    from services.cli.progress import CountProgress
    from training.evaluate import HarnessConfig, format_table
    from training.evaluate.core import mean_row
    from training.evaluate.run import parse_methods, run_evaluation

    specs = parse_methods(["default", result.model_id], ["mean"], mean_store=store_url)
    objects = [catalogue.load(e) for e in catalogue.select(EVAL_OBJECTS)]
    config = HarnessConfig(eval_samples, robust_n, 0)
    with CountProgress("evaluating 3 methods", "views", transient=True) as bar:
        bar(0, len(objects) * eval_samples)
        run = run_evaluation(objects, hand, specs, config, progress=bar)
    for m in run.methods:
        name = m if run.model_ids[m] == m else f"{m} ({run.model_ids[m]})"
        console.print(f"{name}:", highlight=False)
        console.print(format_table(run.rows[m]), highlight=False)
    console.print(_verdict(run, specs, result, mean_row), highlight=False)


def _verdict(run, specs, result, mean_row) -> str:
    """The plain sentence: how the network trained here and the served policy compare with the mean grasp."""
    served, trained, mean = (s.label for s in specs)
    fc = {m: mean_row(run.rows[m]).force_closure_pct for m in (served, trained, mean)}
    n = len(run.rows[trained])
    diff = fc[trained] - fc[mean]
    word = "better than" if diff > 0 else "worse than" if diff < 0 else "level with"
    text = (f"On {n} unseen objects x {run.config.samples_per_object} views, the network trained here "
            f"({result.model_id}) gives a force-closure grasp in {fc[trained]:.0f} % of views, the "
            f"mean-grasp baseline (always the mean training grasp) in {fc[mean]:.0f} %: the network is "
            f"{word} the mean grasp ({diff:+.0f} points); the served policy ({run.model_ids[served]}) "
            f"reaches {fc[served]:.0f} %.")
    m = result.metrics
    if "val_pos_mm" in m and "baseline_pos_mm" in m:
        text += (f" On its validation objects it misses the label grasp by {m['val_pos_mm']:.0f} mm / "
                 f"{m['val_rot_deg']:.0f} deg, the mean grasp by {m['baseline_pos_mm']:.0f} mm / "
                 f"{m['baseline_rot_deg']:.0f} deg.")
    return text


def _serve_and_query(out: Path, obj: ObjectModel) -> None:
    """Step 6: render a view of ``obj`` (``query_depth.png``), start the API on a free port, POST it."""
    import httpx
    import numpy as np
    import uvicorn

    from services.api import create_app
    from shared.geometry.camera import CameraIntrinsics
    from shared.inference.depth_io import encode_png16
    from shared.rendering.poses import PoseSamplerConfig
    from shared.rendering.pybullet_renderer import PyBulletRenderer
    from shared.rendering.views import render_view

    camera = CameraIntrinsics()
    hull = obj.mesh.convex_hull.vertices
    depth, _ = render_view(obj, hull, PyBulletRenderer(camera), PoseSamplerConfig(), np.random.default_rng(7))
    png = out / "query_depth.png"
    png.write_bytes(encode_png16(depth))
    port = _free_port()
    server = uvicorn.Server(uvicorn.Config(create_app(), host="127.0.0.1", port=port, log_level="warning"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    try:
        base = f"http://127.0.0.1:{port}"
        _wait_ready(base)
        form = {"fx": camera.fx, "fy": camera.fy, "cx": camera.cx, "cy": camera.cy}
        console.print(f"{png.name}: {camera.width} x {camera.height} px, intrinsics fx {camera.fx:.4f} "
                      f"fy {camera.fy:.4f} cx {camera.cx} cy {camera.cy} (the training camera; the same "
                      f"numbers work with depthgrasp predict {png.name} --fx ... --cy ...)", highlight=False)
        r = httpx.post(f"{base}/grasp", files={"depth": (png.name, png.read_bytes(), "image/png")},
                       data={k: str(v) for k, v in form.items()}, params={"visualize": "true"}, timeout=30)
        _show_response(png, r.status_code, r.json())
    finally:
        server.should_exit = True
        thread.join(timeout=10)


def _wait_ready(base: str) -> None:
    """Poll ``base/readyz`` until it answers 200 (at most about 20 s; then the request says why)."""
    import httpx

    for _ in range(200):
        try:
            if httpx.get(f"{base}/readyz", timeout=1).status_code == 200:
                break
        except httpx.HTTPError:
            pass
        time.sleep(0.1)


def _show_response(png: Path, status: int, body: dict) -> None:
    """Print the ``POST /grasp`` answer; save the server's drawing beside ``png`` (``*_view.png``)."""
    import base64

    import numpy as np

    if status != 200:
        console.print(f"[red]POST /grasp -> {status}: {body}[/]")
        return
    view = png.with_name(png.stem + "_view.png")  # 8-bit, colour-mapped, the grasp drawn (the server's)
    view.write_bytes(base64.b64decode(body["visualization_png_base64"]))
    console.print(f"{png.name} is 16-bit millimetres (dark in an image viewer); {view.name}: the same "
                  "depth colour-mapped (near yellow, far blue) with the returned grasp drawn",
                  highlight=False)
    pose = body["pose"]
    console.print(f"POST /grasp {png.name} -> {status}: "
                  f"position {np.round(pose['position'], 3)} m, "
                  f"rpy {np.round(pose['rpy'], 2)} rad; AVPP {body['avpp']}; "
                  f"total {body['timings_ms'].get('total', float('nan')):.1f} ms")


def demo(
    out: Annotated[Path | None, typer.Option("--out", help="Output folder (default HOME/demo).")] = None,
    samples_per_object: Annotated[int, typer.Option("--samples-per-object", min=1)] = 96,
    epochs: Annotated[int, typer.Option("--epochs", min=1)] = 3,
    eval_samples: Annotated[int, typer.Option(
        "--eval-samples", min=1, help="Views per evaluation object.")] = 8,
    robust_n: Annotated[int, typer.Option(
        "--robust-n", min=0, help="Displaced copies per evaluated grasp.")] = 100,
    serve: Annotated[bool, typer.Option(
        "--serve/--no-serve", help="Finish with a POST /grasp round trip.")] = True,
) -> None:
    """Run the whole pipeline: plan, generate, train, evaluate, serve."""
    from shared.home import home

    run_demo(out or home() / "demo", samples_per_object, epochs, eval_samples, robust_n, serve)


def register(app: typer.Typer) -> None:
    """Add ``demo`` to ``app``."""
    app.command("demo")(demo)
