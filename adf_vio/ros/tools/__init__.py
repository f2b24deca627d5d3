"""ROS 2 tools beside the node: bag replay, echo, record, the soak run and the latency bench.

None of them is needed by ``vio_node`` (:mod:`adf_vio.ros.node`); they feed it or read it.
"""
