"""``terrain-rl export-policy POLICY.npz -o policy.onnx``: a trained policy as ONNX, for onnxruntime on the rover."""

from __future__ import annotations


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "export-policy", help="export a trained policy (weights .npz) to ONNX for onnxruntime, no torch needed",
        description="Export the deterministic actor of a policy weights file (what terrain-rl train writes as "
                    "best_policy.npz) to ONNX: inputs map (uint8), goal, speed; outputs action and scores. Run it "
                    "with terrain_rl.rl.OnnxPolicy (onnxruntime, no torch), or give the .onnx to evaluate-policy.",
    )
    p.add_argument("policy", help="a policy weights .npz (e.g. runs/NAME/best_policy.npz)")
    p.add_argument("-o", "--output", required=True, help="the .onnx file to write")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..rl.onnx_policy import OnnxPolicy, export_onnx
    from ._common import check_output

    check_output(args.output, (".onnx",), what="ONNX policy")
    out = export_onnx(args.policy, args.output)
    policy = OnnxPolicy(out)
    print(f"wrote {out}: {policy.header['action_space']['type']} actions from "
          f"{', '.join(i.name for i in policy.session.get_inputs())} ({out.stat().st_size / 1024:.0f} KiB)")
    return 0
