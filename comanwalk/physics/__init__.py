"""The physics the paper adds to the rigid bodies: the series-elastic actuators and their
decentralized motor PID (eq. 1), the corner spring-damper ground with stick-slip friction
(eqs. 2-3, Table 1) and the support-polygon geometry. Pure numpy; no engine."""
