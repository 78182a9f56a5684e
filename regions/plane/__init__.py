"""The 3D IP's regions in the (γ0, v0) plane (thesis Ch. 5, App. E): :mod:`.multistep`, the
n-step NLP of a goal gait and its compiled libraries; :mod:`.grid`, the membership grids C_n
and the boundary method (``PlaneGrid``, ``PlaneRegions``); :mod:`.capture`, the 3D LIP's capture
regions on the ground; :mod:`.counting`, the counting rule 5.1 against the Jacobian ranks."""
