/* The emlearn side of the comparison figures: emlearn's generated model (EMLEARN_MODEL, a
 * header made by emlearn_c.py, which defines `float dtpo_em_predict(const FEATURE_T *, int32_t)`),
 * called by the harness as it is, or a model of the same signature returning a constant
 * (DTPO_EM_TRIVIAL) for the baseline image. FEATURE_T is float or int16_t. */
#include <stdint.h>

#ifdef DTPO_EM_TRIVIAL
float dtpo_em_predict(const FEATURE_T *features, int32_t features_length)
{
    (void)features;
    (void)features_length;
    return 0.5f;
}
#else
#include EMLEARN_MODEL
#endif
