"""Mutual TLS and access control: the local PKI, the router ACL and the ACL denial log.

May import: agent.
"""
