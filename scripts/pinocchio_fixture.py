"""Writes a Pinocchio fixture (tests/fixtures/NAME_pinocchio.json) for a URDF: M, C, Ṁ, g,
C q̇ + g, the tip's pose, its position Jacobian and J̇q̇ at 24 random states, in the format of the
fixtures in ../shared/fixtures. Usage: python3 scripts/pinocchio_fixture.py URDF TIP NAME
(needs `pip install pin`)."""
import json, sys
import numpy as np
import pinocchio as pin

urdf, tip, name = sys.argv[1:4]
model = pin.buildModelFromUrdf(urdf)
data = model.createData()
fid = model.getFrameId(tip)
rng = np.random.default_rng(20261216)
samples = []
for _ in range(24):
    q = rng.uniform(-np.pi, np.pi, model.nq)
    qd = rng.uniform(-2.0, 2.0, model.nv)
    M = pin.crba(model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    C = pin.computeCoriolisMatrix(model, data, q, qd).copy()
    g = pin.computeGeneralizedGravity(model, data, q).copy()
    nle = pin.nonLinearEffects(model, data, q, qd).copy()
    pin.computeAllTerms(model, data, q, qd)
    Mdot = (C + C.T)
    pin.forwardKinematics(model, data, q, qd, np.zeros(model.nv))
    pin.updateFramePlacements(model, data)
    J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)
    a = pin.getFrameClassicalAcceleration(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
    oMf = data.oMf[fid]
    samples.append({
        "q": q.tolist(), "qd": qd.tolist(), "M": M.tolist(), "C": C.tolist(), "Mdot": Mdot.tolist(),
        "g": g.tolist(), "nle": nle.tolist(), "ee_pos": oMf.translation.tolist(),
        "ee_rot": oMf.rotation.tolist(), "J_pos": J[:3].tolist(), "Jdot_qd_pos": a.linear.tolist(),
    })
out = {
    "generator": f"Pinocchio {pin.__version__}", "urdf": urdf.split("/")[-1], "ee_frame": tip,
    "gravity": model.gravity.linear.tolist(),
    "joint_names": [model.names[i] for i in range(1, model.njoints)],
    "note": "C is Pinocchio's computeCoriolisMatrix; C is not unique, C*qd and Mdot=C+C^T are.",
    "samples": samples,
}
json.dump(out, open(f"tests/fixtures/{name}_pinocchio.json", "w"), indent=1)
