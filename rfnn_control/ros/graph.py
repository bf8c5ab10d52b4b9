"""
Questions to the ROS graph: who subscribes, who publishes, what a node waits for.

The plant's start gate waits until each topic has its subscribers
(``parse_wait_spec`` reads ``--wait-for TOPIC=N``); the counts exclude the
asking node's own subscriptions.
"""
from __future__ import annotations


def parse_wait_spec(items) -> dict:
    """
    Parse ``--wait-for`` items: ['/joint_states=2', ...] -> {'/joint_states': 2}.

    Parameters
    ----------
    items : iterable of str or None
        The ``--wait-for`` values.

    Returns
    -------
    dict
        Topic name -> number of subscriptions to wait for.

    Raises
    ------
    ValueError
        An item that is not TOPIC=N, named in the message.

    """
    out = {}
    for item in items or ():
        topic, _, n = item.partition('=')
        if not topic or not n.isdigit():
            raise ValueError(f'--wait-for expects TOPIC=N, got {item!r}')
        out[topic] = int(n)
    return out


def subscriptions_in_graph(node, topic: str) -> int:
    """Return every subscription on ``topic`` (resolved in the node's namespace) in the graph."""
    return len(node.get_subscriptions_info_by_topic(node.resolve_topic_name(topic)))


def subscriptions_seen(node, topic: str, own_publishers: dict) -> int:
    """
    Return the subscriptions on ``topic`` other than the node's own.

    Parameters
    ----------
    node : rclpy.node.Node
        The asking node.
    topic : str
        The topic name.
    own_publishers : dict
        Topic -> this node's publisher: for those topics the matched
        subscriptions count, else those the graph reports.

    Returns
    -------
    int

    """
    if topic in own_publishers:
        return own_publishers[topic].get_subscription_count()
    me = (node.get_name(), node.get_namespace())
    return sum(1 for i in node.get_subscriptions_info_by_topic(node.resolve_topic_name(topic))
               if (i.node_name, i.node_namespace) != me)


def publishers_seen(node, topic: str) -> int:
    """Return the publishers on ``topic`` other than the node's own."""
    me = (node.get_name(), node.get_namespace())
    return sum(1 for i in node.get_publishers_info_by_topic(node.resolve_topic_name(topic))
               if (i.node_name, i.node_namespace) != me)
