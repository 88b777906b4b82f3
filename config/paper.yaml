# The paper's flexible vehicle (Table 4). I = 2.6e-5 m^4 (garbled in the OCR; this value
# reproduces the paper's Table 1). Works with the CLI (--params) and the node (--params-file).
/**:
  ros__parameters:
    vehicle:
      mass: 603.043          # kg
      length: 4.25           # m, spring to spring (CG at 2.125 m from each end)
      youngs_modulus: 210.0e9
      area_moment: 2.6e-05
      density: 7850.0
    suspension:
      front: {stiffness: 35000.0, damping: 2570.0}
      rear: {stiffness: 32000.0, damping: 2480.0}
    model:
      type: flexible
      # model.basis / model.flexible_modes: the defaults (augmented, 0 = automatic; docs/convergence.md).
      # The paper's own model, its "first four modes": basis: analytical, flexible_modes: 2.
