# The paper's experimental rig (Table 5): a steel beam on two springs, no dampers given.
# I = 5.57e-10 m^4 (garbled in the OCR; this value reproduces the paper's Table 2).
/**:
  ros__parameters:
    vehicle:
      mass: 1.7786
      length: 1.025
      youngs_modulus: 210.0e9
      area_moment: 5.57e-10
      density: 7850.0
    suspension:
      front: {stiffness: 13757.0, damping: 0.0}
      rear: {stiffness: 13757.0, damping: 0.0}
    model:
      type: flexible
      # The rig's springs are stiff against its beam (k L^3 / E I ~ 130): the rigid-like
      # modes bend a lot, and the plain bending basis puts the first mode 16 % high.
      # The augmented basis adds their chordless shapes and is exact for the first 4 modes.
      # The default (model.flexible_modes 0, automatic) keeps 8 bending modes here: against a
      # 96-element FEM (bench/convergence.py roads) they leave 1.2e-4 in bounce and pitch (0.12 of
      # the tolerance, docs/convergence.md); 2 modes left 6.6 % in bounce (build_model warned, rightly).
      basis: augmented
