"""Analyses of solved motions and of single joint loads: GH stability and cartilage contact pressure."""
