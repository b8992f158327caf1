"""Time per photo-world frame, and example photos of both days.

Renders frames of survey presets with the photo world's ray caster (no dataset is written) and
prints, per frame and day, the wall time and the process CPU time (the CPU time is what one core
spends; on a shared machine the wall time is longer). With ``--out`` each photo is saved as
``<preset>_f<frame>_<db_day|query_day>.png``.

    python benchmarks/photo_world_frames.py survey_hills:13,15 survey_highrise:10 --out runs/photo_world
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np

from lsgsfw.data.photo_world.generate import flight_directions, frame_days, plan_photo_world
from lsgsfw.data.photo_world.params import PhotoWorldParams
from lsgsfw.data.photo_world.render import render_photo
from lsgsfw.data.synthetic_uav.flight import camera_centres
from lsgsfw.data.synthetic_uav.presets import preset_params
from lsgsfw.io.images import write_image
from phase23_cases import print_machine


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("frames", nargs="+", help="PRESET:FRAME[,FRAME...], e.g. survey_hills:13,15")
    parser.add_argument("--out", type=Path, default=None, help="save the photos here")
    parser.add_argument("--supersample", type=int, default=PhotoWorldParams.supersample)
    args = parser.parse_args()
    print_machine()
    cpu_times = []
    for spec in args.frames:
        preset, _, frames = spec.partition(":")
        params = preset_params(preset)
        photo = PhotoWorldParams(supersample=args.supersample)
        camera, poses, scene = plan_photo_world(params, photo)
        days = frame_days(params, photo, len(poses))
        query_day = next(d for i, d in enumerate(days) if i % params.query_every == params.query_offset)
        db_day = next(d for i, d in enumerate(days) if i % params.query_every != params.query_offset)
        directions = flight_directions(camera_centres(poses))
        print(f"{preset}: {scene.summary()}")
        for i in [int(f) for f in frames.split(",")] if frames else [0]:
            for label, day in (("db_day", db_day), ("query_day", query_day)):
                wall, cpu = time.perf_counter(), time.process_time()
                frame = render_photo(scene, camera.K.numpy(), poses[i].numpy(), camera.width, camera.height, day, photo, np.random.default_rng(i), directions[i])
                wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
                cpu_times.append(cpu)
                print(f"  frame {i:2d} {label:9s} {camera.width}x{camera.height} supersample {photo.supersample}: wall {wall:.2f} s, cpu {cpu:.2f} s")
                if args.out is not None:
                    write_image(args.out / f"{preset}_f{i:02d}_{label}.png", frame.image)
    print(f"cpu per frame: median {statistics.median(cpu_times):.2f} s, max {max(cpu_times):.2f} s over {len(cpu_times)} frames")


if __name__ == "__main__":
    main()
