"""Estimation: the EKFs' models (:mod:`.models`), the Kalman update (:mod:`.kalman`), the
continuous-discrete EKF (:mod:`.ekf`), the target filters by name (:mod:`.target_filters`), every
chaser's filter bank (:mod:`.filter_bank`), consistency statistics (:mod:`.consistency`), the
target's kinematics from an estimate (:mod:`.kinematics`) and derivative filters (:mod:`.derivative`)."""
