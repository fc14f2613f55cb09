# Quarter-bogie of eqs. (9)-(12) for the Vossloh 4100 tram of Alicante line 1.
source: >-
  Real et al., "Development of a system to obtain vertical track geometry
  measuring axle-box accelerations from in-service trains", Journal of
  Vibroengineering (Universitat Politecnica de Valencia), Table 3; masses and
  suspension from the operator FGV, k1 from eq. (7).
kind: vehicle
vehicle:
  m1_kg: 130.0
  m2_kg: 8362.5
  k1_N_per_m: 1.55e7
  k2_N_per_m: 4.5e5
  c2_N_s_per_m: 30000.0
  # not in Table 3: the Vossloh 4100 motor bogie wheelbase, stated assumption
  wheelbase_m: 1.8
