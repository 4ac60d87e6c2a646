/*
 * golfrig_row.h -- the controller's columns of a result row (rigs.outputs' layout), written
 * by both C writers of rows: the compiled core (golfrig_ccore.c) and the batch
 * (golfrig_batch.c).  Include after golfrig_gen.h (golfrig_ControlOutput).
 */
#ifndef GOLFRIG_ROW_H
#define GOLFRIG_ROW_H

/* Columns 10-15: theta, dtheta, E, E_star (the law's), E_st (the stop's energy), phase. */
static inline void golfrig_row_energy(double *r, const golfrig_ControlOutput *o, double e_st) {
    r[10] = o->theta;
    r[11] = o->dtheta;
    r[12] = o->E;
    r[13] = o->E_star;
    r[14] = e_st;
    r[15] = o->phase;
}

#endif /* GOLFRIG_ROW_H */
