"""Any underwater arm as data (:class:`ArmSpec`), its dynamics (:class:`SerialArmModel`) and its tasks
(:class:`ArmSetpoint`, :class:`ArmPath`); docs/arms.md.

    from uwmanip_gym.arms import SerialArmModel, alpha5, alpha5_path, paper_arm
    model = SerialArmModel(paper_arm())
    model.forward_dynamics(q, qd, tau, current=(0.2, 0.0, 0.0))
    task = alpha5_path()                      # tasks: uwmanip_gym.arms.tasks
    task.check_reference(SerialArmModel(alpha5()))
"""

from uwmanip_gym.arms.alpha5 import alpha5
from uwmanip_gym.arms.model import SerialArmModel, chain_coefficients
from uwmanip_gym.arms.paper import paper_arm
from uwmanip_gym.arms.plant import PlantBasis, scaled_spec
from uwmanip_gym.arms.spec import MAX_CYLINDERS, MAX_JOINTS, ArmSpec, Cylinder, Fluid, Joint, Link
from uwmanip_gym.arms.tasks import (ALPHA5_WORK_POSE, ArmPath, ArmReference, ArmSetpoint, ArmTask, ReferenceCheck,
                                    alpha5_path, alpha5_positioning, random_arm_path, random_arm_setpoint)
from uwmanip_gym.arms.urdf import from_urdf, to_urdf

__all__ = ["ALPHA5_WORK_POSE", "MAX_CYLINDERS", "MAX_JOINTS", "ArmPath", "ArmReference", "ArmSetpoint", "ArmSpec",
           "ArmTask", "Cylinder", "Fluid", "Joint", "Link", "PlantBasis", "ReferenceCheck", "SerialArmModel", "alpha5", "alpha5_path",
           "alpha5_positioning", "chain_coefficients", "from_urdf", "paper_arm", "random_arm_path",
           "random_arm_setpoint", "scaled_spec", "to_urdf"]
