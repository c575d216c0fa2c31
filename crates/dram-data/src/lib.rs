//! Conversation data: skeleton and forward kinematics, BVH, npy feature sessions, synthetic dyadic conversations, import, APE and PCK.
